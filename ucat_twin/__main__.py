from ucat_twin.app.cli import entry

entry()
