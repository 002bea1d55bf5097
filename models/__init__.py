"""SpotMicro model files, installed as `drake_metaloco.models` (see README.md)."""
