"""The command line's memory pages: numpy's huge-page advice off unless the user set it."""

from __future__ import annotations

import pytest

from calib.cli import small_pages

multiarray = pytest.importorskip("numpy._core.multiarray")


@pytest.fixture
def restore_hugepage():
    before = multiarray._get_madvise_hugepage()
    yield
    multiarray._set_madvise_hugepage(before)


def test_small_pages_turns_numpys_hugepage_advice_off(monkeypatch, restore_hugepage):
    monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
    multiarray._set_madvise_hugepage(True)
    small_pages()
    assert multiarray._get_madvise_hugepage() is False


def test_small_pages_leaves_a_users_setting(monkeypatch, restore_hugepage):
    monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
    multiarray._set_madvise_hugepage(True)
    small_pages()
    assert multiarray._get_madvise_hugepage() is True
