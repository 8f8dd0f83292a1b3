from sb3_contrastive.zoo.cli import main

main()
