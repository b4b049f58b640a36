"""The pocketsphinx version a track's engine names, read without the package metadata."""

from __future__ import annotations

from importlib import metadata

from usdface.speech import sphinx


def test_the_version_is_the_installed_packages():
    assert sphinx.version() == metadata.version("pocketsphinx")
