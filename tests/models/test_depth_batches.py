"""Which pairs each depth-training step uses: one shuffle per epoch, and batches mixed from two parts (real pairs
and simulated ones, `train depth --mix-sim`), each following from the step alone so a resumed run draws the same."""

from __future__ import annotations

import numpy as np
import pytest

from models.depth.batches import epoch_perm, mix_takes, mixed_indices, part_indices


def test_one_part_walks_each_epochs_shuffle_in_order() -> None:
    n, take, seed = 10, 3, 5
    steps_per_epoch = n // take  # the last pair of an epoch that does not fill a batch waits for the next shuffle
    first = np.concatenate([part_indices(s, n, take, seed) for s in range(steps_per_epoch)])
    np.testing.assert_array_equal(first, epoch_perm(n, seed, 0)[: steps_per_epoch * take])
    assert len(set(first.tolist())) == len(first)  # no pair twice within an epoch
    np.testing.assert_array_equal(part_indices(steps_per_epoch, n, take, seed), epoch_perm(n, seed, 1)[:take])
    assert not np.array_equal(epoch_perm(n, seed, 0), epoch_perm(n, seed, 1))
    np.testing.assert_array_equal(part_indices(0, 2, 8, seed), epoch_perm(2, seed, 0))  # a batch larger than the part


def test_mixed_batches_take_a_fixed_share_of_each_part() -> None:
    assert mix_takes(8, 0.0) == (8, 0) and mix_takes(8, 0.5) == (4, 4) and mix_takes(8, 0.25) == (6, 2)
    assert mix_takes(8, 0.01) == (7, 1) and mix_takes(8, 0.99) == (1, 7)  # at least one of each
    with pytest.raises(ValueError, match=r"in \[0, 1\)"):
        mix_takes(8, 1.0)
    sizes, takes = (6, 100), (4, 4)
    seen_sim: set[int] = set()
    for step in range(12):
        idx = mixed_indices(step, sizes, takes, seed=0)
        real, sim = idx[:4], idx[4:]
        assert ((real >= 0) & (real < 6)).all() and ((sim >= 6) & (sim < 106)).all()
        seen_sim.update(sim.tolist())
    assert len(seen_sim) == 48  # 12 steps x 4: the simulated part is still in its first epoch, no repeats
    # while the six real pairs have gone round their epochs (one batch of 4 an epoch) again and again
    np.testing.assert_array_equal(mixed_indices(7, sizes, takes, 0), mixed_indices(7, sizes, takes, 0))
    np.testing.assert_array_equal(mixed_indices(3, (6,), (4,), 0), part_indices(3, 6, 4, 0))
