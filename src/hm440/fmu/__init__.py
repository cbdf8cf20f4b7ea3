"""The FMU layer: interface tables (stdlib), the pythonfmu slave base, the build."""
