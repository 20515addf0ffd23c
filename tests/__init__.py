"""The test suite; one folder per part of the package (tests/<part>/test_<module>.py)."""
