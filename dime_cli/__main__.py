import os

try:
    from dime_cli.cli import run
except KeyboardInterrupt:  # Ctrl-C while the command line loads: nothing was started
    os.write(2, b"interrupted: nothing was saved\n")
    os._exit(130)

run()
