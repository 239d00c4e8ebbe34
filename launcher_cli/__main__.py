from launcher_cli.cli import main

main()
