"""Episodes in batches of lanes over processes (`studies.batched`, what `beaconbot
layouts` and `beaconbot sweep` run): the chunks cover every episode once, never mix
batch keys, and a layouts table is the same one at a time and in batches."""

from hypothesis import given, settings
from hypothesis import strategies as st

from beaconbot.cli import main
from beaconbot.studies.batched import chunks


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.none(), st.integers(0, 3)), min_size=1, max_size=60),
       st.integers(1, 20), st.integers(1, 8))
def test_chunks_cover_every_episode_once_by_key(keys, lanes, workers):
    out = chunks(keys, lanes, workers)
    flat = sorted(i for c in out for i in c)
    assert flat == list(range(len(keys)))
    for c in out:
        assert 1 <= len(c) <= lanes
        assert len({keys[i] for i in c}) == 1
        if keys[c[0]] is None:                 # an episode that cannot share a batch
            assert len(c) == 1
    lens = [len(c) for c in out]
    assert lens == sorted(lens, reverse=True)
    for k in set(keys) - {None}:                # a group spreads over the workers
        g = sum(kk == k for kk in keys)
        n_chunks = sum(keys[c[0]] == k for c in out)
        assert n_chunks >= min(g, -(-g // lanes), workers * g // len(keys))
        sizes = [len(c) for c in out if keys[c[0]] == k]
        assert max(sizes) - min(sizes) <= 1     # cut evenly


def test_layouts_table_is_the_same_in_batches_and_one_at_a_time(tmp_path):
    args = ["-q", "layouts", "--tasks", "gates,heap", "--seeds", "0,1,2,3"]
    codes = [main(args + ["--lanes", "1", "--jobs", "1", "--out", str(tmp_path / "one")]),
             main(args + ["--out", str(tmp_path / "batch")])]
    assert codes[0] == codes[1]
    one = (tmp_path / "one" / "layouts.csv").read_text()
    assert one == (tmp_path / "batch" / "layouts.csv").read_text()
    assert len(one.splitlines()) == 9
