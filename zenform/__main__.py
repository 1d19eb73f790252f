from zenform.cli.main import app

app(prog_name="zenform")
