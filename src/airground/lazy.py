"""Packages whose public names load on first use: `import airground` stays light (airground.__main__), and a
law's package can import the records of another without loading the rest of it (a cycle otherwise)."""

import importlib


def exports(package: str, names: dict):
    """The module __getattr__ of package, whose public names (names: name -> module, relative to package)
    are imported from their module when first asked for."""

    def __getattr__(name):
        if name in names:
            return getattr(importlib.import_module(f"{package}.{names[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
