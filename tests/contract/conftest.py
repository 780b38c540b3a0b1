"""The contract modules share their per-backend plumbing and lifecycle checks through
:mod:`._registered`; its asserts are rewritten like a test module's (registered here, before
the test modules import it), so a failing check shows its values."""

import pytest

pytest.register_assert_rewrite(f"{__package__}._registered" if __package__ else "_registered")
