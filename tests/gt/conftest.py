"""The gt tests use the truth_session / built_session fixtures of tests/conftest.py."""
