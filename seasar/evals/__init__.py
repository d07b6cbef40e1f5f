"""The paper's evaluations behind ``seasar eval ...`` (what the command modules in :mod:`seasar.cli` run)."""
