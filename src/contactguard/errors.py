"""One small exception hierarchy. Messages are for people: they name the file,
the record, what was expected and what to do. The CLI prints them as one line."""


class ContactguardError(Exception):
    """Base of every error a user can cause and fix."""


class ConfigError(ContactguardError):
    """A configuration value is missing, unknown or out of range."""


class RecordingError(ContactguardError):
    """A recording (MCAP file, CSV session folder, image) cannot be read as asked."""


class DatasetError(ContactguardError):
    """Tables do not fit together (layouts differ, nothing left after alignment...)."""


class ModelError(ContactguardError):
    """A model cannot be built, loaded, or does not fit the data or the stream."""


class RegistryError(ContactguardError):
    """The MLflow registry does not hold what was asked for."""
