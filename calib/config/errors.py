"""Config errors: each names the file, the line where known, and the dotted field."""

from __future__ import annotations

__all__ = ["ConfigError", "ConfigErrors"]


class ConfigError(ValueError):
    """One problem in one config file.

    ``str(err)`` is the single line a command prints:
    ``fleet_configs/trains/T1.yaml:12: camera.fx: must be > 0, got -3.0``.
    """

    def __init__(self, file: str | None, line: int | None, field: str | None, message: str) -> None:
        self.file = file
        self.line = line
        self.field = field
        self.message = message
        super().__init__(self.one_line())

    def one_line(self) -> str:
        where = ""
        if self.file:
            where = f"{self.file}:{self.line}: " if self.line else f"{self.file}: "
        what = f"{self.field}: " if self.field else ""
        return f"{where}{what}{self.message}"

    def as_dict(self) -> dict:
        return {"file": self.file, "line": self.line, "field": self.field, "message": self.message}


class ConfigErrors(ValueError):
    """Several problems found in one pass; ``str`` is the first, with a count."""

    def __init__(self, errors: list[ConfigError]) -> None:
        if not errors:
            raise ValueError("ConfigErrors needs at least one error")
        self.errors = list(errors)
        more = f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})" if len(errors) > 1 else ""
        super().__init__(errors[0].one_line() + more)

    @property
    def first(self) -> ConfigError:
        return self.errors[0]
