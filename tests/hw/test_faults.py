"""bruce.hw.faults: the --inject syntax, seeded draws, and a count of every fault actually injected."""

from __future__ import annotations

import pytest

from bruce.hw.faults import KINDS, Faults


def test_parse_sets_the_rates_and_refuses_bad_specs():
    f = Faults.parse(["corrupt:0.005", "drop:0.25"], seed=3)
    assert (f.corrupt, f.drop, f.delay, f.seed) == (0.005, 0.25, 0.0, 3)
    assert Faults.parse([]) == Faults()
    for spec, words in (("bitflip:0.1", "unknown fault kind 'bitflip'"), ("drop:x", "bad rate"),
                        ("drop:1.5", "rate must be in [0, 1]"), ("drop:-0.1", "rate must be in [0, 1]")):
        with pytest.raises(ValueError) as e:
            Faults.parse([spec])
        assert words in str(e.value) and "\n" not in str(e.value)
    assert all(k in str(pytest.raises(ValueError, Faults.parse, ["x:1"]).value) for k in KINDS)


def test_hit_counts_only_what_happened_and_is_reproducible_by_seed():
    a, b = Faults(drop=0.3, seed=11), Faults(drop=0.3, seed=11)
    seq_a = [a.hit("drop") for _ in range(1000)]
    assert seq_a == [b.hit("drop") for _ in range(1000)]
    assert a.injected["drop"] == sum(seq_a) and 200 < sum(seq_a) < 400
    z = Faults()
    assert not any(z.hit(k) for k in KINDS for _ in range(100)) and not z.injected
    always = Faults(garbage=1.0)
    assert all(always.hit("garbage") for _ in range(10)) and always.injected["garbage"] == 10


def test_corrupt_bytes_flips_one_bit_per_selected_byte():
    data = bytes(range(64))
    assert Faults().corrupt_bytes(data) is data           # rate 0: untouched, no copy
    f = Faults(corrupt=1.0, seed=2)
    out = f.corrupt_bytes(data)
    assert len(out) == len(data)
    assert all(bin(x ^ y).count("1") == 1 for x, y in zip(data, out))
    assert f.injected["corrupt"] == 1 and f.injected["corrupt_bytes"] == 64   # one packet, 64 bytes
    g = Faults(corrupt=0.1, seed=5)
    outs = [g.corrupt_bytes(data) for _ in range(50)]
    flipped = sum(bin(x ^ y).count("1") for o in outs for x, y in zip(data, o))
    assert flipped == g.injected["corrupt_bytes"]
    assert g.injected["corrupt"] == sum(o != data for o in outs)


def test_garbage_is_1_to_11_random_bytes():
    f = Faults(seed=4)
    lengths = {len(f.garbage_bytes()) for _ in range(300)}
    assert lengths <= set(range(1, 12)) and len(lengths) > 5
