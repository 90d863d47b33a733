"""Built-in sweep files (package data): airground sweep NAME."""
