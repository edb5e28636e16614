"""The package version, recorded in every manifest and certificate."""

__version__ = "0.1.0"
