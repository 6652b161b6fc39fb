from hamcheck.cli.main import main

main()
