"""The test runs' ROS domain blocks: two runs at once must not share domains."""

import tempfile

import conftest


def test_concurrent_leases_get_different_blocks_and_a_freed_block_is_reused(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    first, held = conftest._lease_domain_block()
    second, other = conftest._lease_domain_block()  # flock: a second open file conflicts, even in one process
    assert first != second
    assert {first, second} <= set(conftest.DOMAIN_BLOCKS)
    held.close()
    again, third = conftest._lease_domain_block()
    assert again == first
    other.close()
    third.close()
