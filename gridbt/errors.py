"""gridbt's own exceptions: each carries a message a person can act on."""


class GridbtError(Exception):
    """Base of every error gridbt raises on purpose."""


class InputError(GridbtError):
    """Bad input from a file or the command line (exit code 2)."""


class ConfigError(InputError):
    """A mission, grid or calibration file is malformed: names the file and key path."""

    def __init__(self, key: str, message: str, source: str | None = None) -> None:
        self.key = key
        self.message = message
        self.source = source
        super().__init__(self._text())

    def _text(self) -> str:
        where = f"{self.source}: " if self.source else ""
        short = self.key if len(self.key) <= 80 else self.key[:77] + "..."
        key = f"{short}: " if self.key else ""
        return f"{where}{key}{self.message}"

    def with_source(self, source: str) -> "ConfigError":
        """The same error, attributed to a file."""
        return ConfigError(self.key, self.message, self.source or source)

    def under(self, prefix: str) -> "ConfigError":
        """The same error with its key path nested below `prefix`."""
        key = f"{prefix}.{self.key}" if self.key else prefix
        return ConfigError(key, self.message, self.source)


class PlanningError(GridbtError):
    """No route: unreachable goal, dead end, blocked edges (exit code 1)."""


class HardwareError(GridbtError):
    """An adapter failed: port, host, what was expected, what came."""


class CameraError(HardwareError):
    """The camera failed to deliver a usable frame."""


class BaseError(HardwareError):
    """The robot base (I/O board) failed."""
