import os

from nftsm.jit import invalidate_stale_caches


def _package(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub" / "__pycache__").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 2\n")
    return package


def _index(package):
    index = package / "sub" / "__pycache__" / "b.f-1.py311.nbi"
    index.write_bytes(b"index")
    return index


def test_caches_survive_while_sources_are_unchanged(tmp_path):
    package = _package(tmp_path)
    assert invalidate_stale_caches(package)  # no stamp yet: start clean
    index = _index(package)
    assert not invalidate_stale_caches(package)
    assert index.exists()


def test_editing_any_source_drops_every_cache_index(tmp_path):
    package = _package(tmp_path)
    invalidate_stale_caches(package)
    index = _index(package)
    source = package / "a.py"  # another module than the cached function's
    info = source.stat()
    os.utime(source, ns=(info.st_atime_ns, info.st_mtime_ns + 1_000_000))
    assert invalidate_stale_caches(package)
    assert not index.exists()
    assert not invalidate_stale_caches(package)


def test_a_package_it_cannot_write_is_left_alone(tmp_path, monkeypatch):
    package = _package(tmp_path)
    index = _index(package)
    monkeypatch.setattr("nftsm.jit.os.access", lambda path, mode: False)
    assert not invalidate_stale_caches(package)
    assert index.exists()
    assert not (package / "__pycache__").exists()
