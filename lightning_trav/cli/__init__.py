"""The command line's parts: the command registry (torch-free) and the LightningCLI commands."""
