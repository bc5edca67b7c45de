"""Atomic writes and the output transaction (`jaxhex._data._io`): a command's outputs
are renamed into place together at the end, or removed."""

import os

import numpy as np
import pytest

import jaxhex
from jaxhex._data._io import immediate_writes, output_transaction


def test_a_failed_rename_names_the_output_not_the_temporary(tmp_path, monkeypatch):
    target = tmp_path / "out.json"

    def refuse(src, dst):
        raise PermissionError(1, "Operation not permitted", os.fspath(src), os.fspath(dst))

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError) as info:
        jaxhex.write_json(target, {"a": 1})
    assert info.value.filename == os.fspath(target)
    assert not list(tmp_path.iterdir())


def test_outputs_are_renamed_together_at_the_commit(tmp_path):
    a, b, keep = tmp_path / "a.json", tmp_path / "b.npz", tmp_path / "chunk.npz"
    with output_transaction() as tx:
        jaxhex.write_json(a, {"x": 1})
        jaxhex.save_npz(b, x=np.arange(3))
        with immediate_writes():
            jaxhex.save_npz(keep, x=np.arange(2))
        assert keep.exists() and not a.exists() and not b.exists()
        assert tx.commit() == [a, b]
    assert a.exists() and b.exists()
    assert not list(tmp_path.glob(".*.tmp"))


def test_outputs_are_removed_when_the_transaction_is_left_early(tmp_path):
    a = tmp_path / "a.json"
    with pytest.raises(KeyboardInterrupt), output_transaction():
        jaxhex.write_json(a, {"x": 1})
        raise KeyboardInterrupt
    assert not list(tmp_path.iterdir())
