from tdofdi_cli.cli.main import cli

cli()
