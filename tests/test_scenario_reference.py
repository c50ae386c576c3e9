"""docs/scenario.md is the loader's own reference: regenerated from the loader's checks
it is the committed page, and it describes every key the loader accepts, no more."""

from beaconbot.config import reference


def test_the_committed_page_is_the_generated_one():
    assert reference.PAGE.read_text() == reference.reference(), (
        "docs/scenario.md is stale: python -m beaconbot.config.reference --write")


def test_every_accepted_key_is_described_and_no_other():
    accepted = reference.accepted_keys(reference.record())
    described = set(reference.DOCS)
    assert accepted - described == set(), "undocumented keys"
    assert described - accepted == set(), "documented keys the loader does not accept"


def test_every_accepted_key_is_exercised_by_an_example():
    """Each leaf key has its type recorded from a real check (not guessed)."""
    rec = reference.record()
    leaves = {k for k in reference.accepted_keys(rec)
              if k not in ("robot", "camera", "beacons", "stages", "motion", "estimate",
                           "control", "faults") and k not in reference.LISTS_OF_TABLES}
    assert {k for k in leaves if k not in rec.seen and k + "[i]" not in rec.seen} == set()
