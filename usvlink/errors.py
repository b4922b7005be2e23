"""Every exception usvlink and sitl raise on purpose."""


class UsvlinkError(Exception):
    """Base class of the project's own errors."""


class ScenarioError(UsvlinkError):
    """A scenario file is malformed: names the offending key and the reason."""

    def __init__(self, key: str, reason: str) -> None:
        self.key = key
        self.reason = reason
        super().__init__(f"{key}: {reason}")


class RunDirectoryError(UsvlinkError):
    """A run directory is missing files or holds data that cannot be read."""


class EndpointError(UsvlinkError):
    """A network endpoint cannot be opened (port in use, bad address)."""
