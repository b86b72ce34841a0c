"""
NSGA-II's selection and encoding against oracles that share no code with them.

Pareto fronts by brute-force peeling of random objective tables, crowding distances
computed by hand, the crowded-comparison tournament from its definition, and the
chromosome's repair, mutation and crossover checked gene by gene.
"""

import random

from bpo_ros.core.optimization_encoding import Chromosomes, neighbours
from bpo_ros.core.optimization_selection import assign_ranks, select_nsga2
from bpo_ros.core.optimization_selection import sample_indices, sort_nondominated, \
    tournament
from deap import creator
import numpy as np
import pytest


def individuals_of(table):
    """One DEAP individual per row of (coverage, time, manipulability), genes its row index."""
    individuals = []
    for row, values in enumerate(table):
        individual = creator.BpoIndividual([row])
        individual.fitness.values = tuple(float(v) for v in values)
        individuals.append(individual)
    return individuals


def better_or_equal(a, b):
    """Coverage and manipulability up, time down: a is no worse than b in each."""
    return a[0] >= b[0] and a[1] <= b[1] and a[2] >= b[2]


def dominates(a, b):
    return better_or_equal(a, b) and tuple(a) != tuple(b)


def peeled_fronts(table):
    """Row indices front by front: the non-dominated rows of what is left, repeatedly."""
    left = list(range(len(table)))
    fronts = []
    while left:
        front = [i for i in left if not any(dominates(table[j], table[i]) for j in left)]
        fronts.append(front)
        left = [i for i in left if i not in front]
    return fronts


def front_order(table, front):
    """Return a front in its documented order: (coverage, -time, manipulability) down, row."""
    return sorted(front, key=lambda i: (-table[i][0], table[i][1], -table[i][2], i))


def hand_crowding(table, front):
    """
    Per objective: ends infinite, inner rows the gap of their neighbours over 3 x the span.

    Ties keep the order of the previous objective's sort (each sort is stable and starts
    from the last one's order, the first from the front's), as DEAP's assignCrowdingDist
    breaks them.
    """
    distance = dict.fromkeys(front, 0.0)
    order = front_order(table, front)
    for column in range(3):
        order = sorted(order, key=lambda i: table[i][column])
        span = table[order[-1]][column] - table[order[0]][column]
        distance[order[0]] = distance[order[-1]] = float('inf')
        if span == 0:
            continue
        for before, row, after in zip(order, order[1:], order[2:]):
            distance[row] += (table[after][column] - table[before][column]) / (3 * span)
    return distance


def random_table(seed, count=None, distinct=None):
    rng = np.random.default_rng(seed)
    count = count or int(rng.integers(1, 40))
    distinct = distinct or int(rng.choice([2, 3, 6, 1000]))
    return rng.integers(0, distinct, (count, 3)).astype(float)


@pytest.mark.parametrize('seed', range(40))
def test_sort_nondominated_gives_the_brute_force_fronts(seed):
    """
    Same fronts as peeling, in the documented order, cut after k individuals.

    Within a front: fitnesses lexicographically descending in the weighted values
    (coverage, -time, manipulability), equal fitnesses in their order of appearance.
    """
    table = random_table(seed)
    individuals = individuals_of(table)
    expected = peeled_fronts(table)

    fronts = [[ind[0] for ind in front]
              for front in sort_nondominated(individuals, len(individuals))]
    assert fronts == [front_order(table, front) for front in expected]
    assert [ind[0] for ind in sort_nondominated(individuals, len(individuals), True)] == \
        front_order(table, expected[0])
    for k in range(1, len(individuals) + 1):
        cut = [[ind[0] for ind in front] for front in sort_nondominated(individuals, k)]
        held = np.cumsum([len(front) for front in expected])
        assert len(cut) == int(np.searchsorted(held, k)) + 1
        assert cut == fronts[:len(cut)]
    assert sort_nondominated(individuals, 0) == []


def test_sort_nondominated_by_hand():
    """Five plans: two on the first front, a copy of one of them, two behind."""
    table = [(0.9, 10.0, 0.1),   # 0: front 1
             (0.5, 5.0, 0.1),    # 1: front 1 (faster)
             (0.5, 6.0, 0.1),    # 2: dominated by 1 only: front 2
             (0.9, 10.0, 0.1),   # 3: equal to 0: front 1, after 0
             (0.4, 7.0, 0.05)]   # 4: dominated by 1 and 2: front 3
    fronts = sort_nondominated(individuals_of(table), 5)
    assert [[ind[0] for ind in front] for front in fronts] == [[0, 3, 1], [2], [4]]
    assert [[ind[0] for ind in front] for front in sort_nondominated(
        individuals_of(table), 3)] == [[0, 3, 1]]
    assert [[ind[0] for ind in front] for front in sort_nondominated(
        individuals_of(table), 4)] == [[0, 3, 1], [2]]


@pytest.mark.parametrize('seed', range(30))
def test_assign_ranks_puts_the_peel_index_and_the_hand_crowding(seed):
    table = random_table(100 + seed, distinct=int(np.random.default_rng(seed).choice([3, 50])))
    individuals = individuals_of(table)
    fronts = assign_ranks(individuals)
    assert sum(len(front) for front in fronts) == len(individuals)
    for rank, front in enumerate(peeled_fronts(table)):
        distance = hand_crowding(table, front)
        for row in front:
            assert individuals[row].rank == rank
            assert individuals[row].fitness.crowding_dist == pytest.approx(distance[row])


def test_crowding_by_hand():
    """A front of four: ends infinite; the one inner row in every objective, by hand."""
    table = [(0.2, 1.0, 0.4), (0.6, 2.0, 0.1), (0.9, 3.0, 0.3), (1.0, 5.0, 0.2)]
    individuals = individuals_of(table)
    assign_ranks(individuals)
    assert [ind.rank for ind in individuals] == [0, 0, 0, 0]
    # Each gap is over 3 x the span (three objectives).
    # Row 1: coverage (0.9 - 0.2) / 0.8, time (3 - 1) / 4, manipulability an end (0.1).
    # Row 2: coverage (1.0 - 0.6) / 0.8, time (5 - 2) / 4, manipulability (0.4 - 0.2) / 0.3.
    distances = [ind.fitness.crowding_dist for ind in individuals]
    assert distances[0] == distances[3] == float('inf')
    assert distances[1] == float('inf')
    assert distances[2] == pytest.approx((0.4 / 0.8 + 3 / 4 + 0.2 / 0.3) / 3)


@pytest.mark.parametrize('seed', range(30))
def test_select_nsga2_keeps_whole_fronts_then_the_least_crowded(seed):
    table = random_table(200 + seed, count=int(np.random.default_rng(seed).integers(2, 40)))
    individuals = individuals_of(table)
    fronts = peeled_fronts(table)
    for k in range(1, len(individuals) + 1):
        chosen = [ind[0] for ind in select_nsga2(individuals, k)]
        assert len(chosen) == k == len(set(chosen))
        held = 0
        for front in fronts:
            if held + len(front) <= k:
                assert set(front) <= set(chosen)
                held += len(front)
                continue
            picked = [row for row in chosen if row in front]
            assert len(picked) == k - held
            distance = hand_crowding(table, front)
            rest = [row for row in front if row not in picked]
            if picked and rest:
                assert min(distance[r] for r in picked) >= max(distance[r] for r in rest)
            break


def test_select_nsga2_by_hand():
    """Front 1 of three and front 2 of three; k = 4 takes front 1 and front 2's best end."""
    table = [(1.0, 9.0, 0.3), (0.6, 5.0, 0.3), (0.2, 1.0, 0.3),
             (0.9, 9.5, 0.2), (0.5, 6.0, 0.2), (0.3, 8.0, 0.2)]
    individuals = individuals_of(table)
    chosen = [ind[0] for ind in select_nsga2(individuals, 4)]
    # Front 2: rows 3, 4, 5 (row 5: 0.3 coverage at 8 s is beaten by neither 3 nor 4 in
    # time); crowding of the ends is infinite, row 4's finite: 4 goes.
    assert chosen[:3] == [0, 1, 2] and chosen[3] in (3, 5)
    assert [ind[0] for ind in select_nsga2(individuals, 6)] == [0, 1, 2, 3, 4, 5]
    assert sorted(ind[0] for ind in select_nsga2(individuals, 3)) == [0, 1, 2]


@pytest.mark.parametrize('seed', range(20))
def test_tournament_is_the_crowded_best_of_its_draw(seed):
    """Contenders are rng.sample(population, size); the winner: lowest rank, then crowding."""
    table = random_table(300 + seed, count=12, distinct=4)
    individuals = individuals_of(table)
    assign_ranks(individuals)
    for size in (1, 2, 3, 12, 50):
        mine, theirs = random.Random(seed), random.Random(seed)
        for _ in range(10):
            winner = tournament(individuals, size, mine)
            drawn = theirs.sample(individuals, min(size, len(individuals)))
            best_rank = min(ind.rank for ind in drawn)
            best = [ind for ind in drawn if ind.rank == best_rank]
            most = max(ind.fitness.crowding_dist for ind in best)
            assert winner in drawn and winner.rank == best_rank
            assert winner.fitness.crowding_dist == most
            # The first of equal contenders in the draw wins (min keeps the first).
            assert winner is next(ind for ind in best if ind.fitness.crowding_dist == most)


@pytest.mark.parametrize('n, k', [(1, 1), (12, 12), (21, 2), (22, 2), (40, 20), (85, 20),
                                  (86, 20), (100, 20), (100, 5), (100, 6), (50, 6), (50, 5),
                                  (30, 5), (1000, 50), (7, 0)])
def test_sample_indices_are_random_samples_draws(n, k):
    # Each side of both of sample's switches (a pool up to 21, or 21 + 4^ceil(log4(3 k))
    # for k > 5, then a set of the drawn), and the generator left where sample leaves it.
    for seed in range(30):
        mine, theirs = random.Random(seed), random.Random(seed)
        for _ in range(5):
            assert sample_indices(n, k, mine) == theirs.sample(range(n), k)
        assert mine.random() == theirs.random()


def test_tournament_by_hand():
    """Rank beats crowding; at equal rank the larger crowding distance wins."""
    table = [(1.0, 1.0, 1.0), (0.5, 2.0, 0.5), (0.4, 3.0, 0.4)]
    individuals = individuals_of(table)
    for ind, rank, crowding in zip(individuals, (1, 0, 0), (9.0, 0.5, 2.0)):
        ind.rank, ind.fitness.crowding_dist = rank, crowding
    assert tournament(individuals, 3, random.Random(0)) is individuals[2]
    individuals[2].rank = 1
    assert tournament(individuals, 3, random.Random(0)) is individuals[1]


# -- the encoding ------------------------------------------------------------------------


def spread_poses(seed, count, size=3.0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, size, count), rng.uniform(0, size, count),
                            rng.uniform(-np.pi, np.pi, count)])


def gap(poses, a, b):
    return float(np.hypot(*(poses[a, :2] - poses[b, :2])))


def valid(poses, genes, spacing):
    active = [g - 1 for g in genes if g > 0]
    return bool(active) and len(set(active)) == len(active) and all(
        gap(poses, a, b) >= spacing for i, a in enumerate(active) for b in active[i + 1:])


def hand_repair(poses, genes, spacing):
    """Slot by slot: keep a gene if new and spaced from those kept, else 0."""
    kept, out = [], []
    for gene in genes:
        index = gene - 1
        if index >= 0 and index not in kept and \
                all(gap(poses, index, k) >= spacing for k in kept):
            kept.append(index)
            out.append(gene)
        else:
            out.append(0)
    return out


@pytest.mark.parametrize('seed', range(30))
def test_repair_keeps_the_first_spaced_distinct_genes(seed):
    rng = np.random.default_rng(seed)
    poses = spread_poses(seed, 12, size=1.5)
    spacing = float(rng.choice([0.0, 0.3, 0.6]))
    m = int(rng.integers(1, 6))
    chromosomes = Chromosomes(poses, m, spacing, 1, random.Random(seed))
    for _ in range(20):
        genes = [int(g) for g in rng.integers(0, 13, m)]
        expected = hand_repair(poses, genes, spacing)
        repaired = chromosomes.repair(creator.BpoIndividual(genes))
        if any(expected):
            assert list(repaired) == expected
        else:
            # Nothing kept: one slot gets a random placement, the others stay empty.
            assert sum(g > 0 for g in repaired) == 1 and 1 <= max(repaired) <= 12


def test_repair_of_an_empty_chromosome_draws_every_slot_and_every_placement():
    poses = spread_poses(1, 5)
    chromosomes = Chromosomes(poses, 3, 0.0, 1, random.Random(0))
    slots, genes = set(), set()
    for _ in range(300):
        repaired = chromosomes.repair(creator.BpoIndividual([0, 0, 0]))
        slot = next(s for s, g in enumerate(repaired) if g)
        slots.add(slot)
        genes.add(repaired[slot])
    assert slots == {0, 1, 2} and genes == {1, 2, 3, 4, 5}


def test_a_gap_equal_to_the_spacing_is_kept_by_repair():
    poses = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.4999, 0.0]])
    chromosomes = Chromosomes(poses, 3, 0.5, 1, random.Random(0))
    assert list(chromosomes.repair(creator.BpoIndividual([1, 2, 3]))) == [1, 2, 0]
    assert list(chromosomes.repair(creator.BpoIndividual([3, 1, 2]))) == [3, 0, 2]


@pytest.mark.parametrize('seed', range(10))
def test_random_individuals_are_spaced_and_use_every_placement(seed):
    poses = spread_poses(seed, 15)
    chromosomes = Chromosomes(poses, 3, 0.4, 1, random.Random(seed))
    seen = set()
    for _ in range(200):
        genes = list(chromosomes.random_individual())
        assert len(genes) == 3 and valid(poses, genes, 0.4) and min(genes) >= 0
        seen.update(g for g in genes if g)
    assert seen == set(range(1, 16))


def test_spaced_choice_finds_the_one_far_placement_that_random_tries_miss():
    """
    200 placements within 1 cm of the taken one and one exactly 1 m away: the exact fallback.

    Away from the origin (sums of positions are not their differences), and the far one
    at exactly the spacing: allowed (>=), by the random tries and the fallback alike.
    """
    poses = np.zeros((201, 3))
    poses[:, :2] = [3.0, 2.0]
    poses[:200, 0] += np.linspace(0, 0.01, 200)
    poses[200, 0] = 4.0
    chromosomes = Chromosomes(poses, 2, 1.0, 1, random.Random(3))
    assert gap(poses, 0, 200) == 1.0
    for _ in range(20):
        assert chromosomes._spaced_choice([0]) == 200
    assert chromosomes._spaced_choice([0, 200]) == -1
    # From the far one only placement 0 is a whole metre away; the rest are closer.
    assert chromosomes._spaced_choice([200]) == 0
    for _ in range(20):
        assert valid(poses, chromosomes.random_individual(), 1.0)


def test_spaced_choice_never_returns_a_taken_placement():
    """No spacing, all placements but one taken: the fallback finds that one, or none."""
    poses = spread_poses(7, 201)
    chromosomes = Chromosomes(poses, 2, 0.0, 1, random.Random(4))
    taken = [i for i in range(201) if i != 7]
    for _ in range(20):
        assert chromosomes._spaced_choice(taken) == 7
    assert chromosomes._spaced_choice(list(range(201))) == -1


def test_spaced_choice_of_nothing_taken_and_nothing_left():
    poses = np.zeros((3, 3))
    poses[:, 0] = [0.0, 0.1, 0.2]
    chromosomes = Chromosomes(poses, 3, 1.0, 1, random.Random(0))
    assert {chromosomes._spaced_choice([]) for _ in range(100)} == {0, 1, 2}
    for taken in ([0], [1], [2], [0, 1, 2]):
        assert chromosomes._spaced_choice(taken) == -1
    assert sum(g > 0 for g in chromosomes.random_individual()) == 1


def test_mutation_switches_off_steps_to_a_neighbour_or_draws_anew():
    """
    One mutated gene of two, many times: the three moves at their odds (0.1, 0.45, 0.45).

    Poses on a 10 x 10 grid; the second gene far away. A neighbour is one of the 12
    nearest; a fresh draw is almost never one of them.
    """
    xs, ys = np.meshgrid(np.arange(10.0), np.arange(10.0))
    poses = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(100)])
    chromosomes = Chromosomes(poses, 2, 0.0, 1, random.Random(5))
    near = neighbours(poses, 12)
    off = stepped = fresh = same = 0
    trials = 4000
    for _ in range(trials):
        individual = creator.BpoIndividual([1, 100])
        before = list(individual)
        after = chromosomes.mutate(individual)
        changed = [s for s in range(2) if after[s] != before[s]]
        if not changed:
            same += 1
            continue
        assert len(changed) == 1
        slot = changed[0]
        gene = after[slot]
        if gene == 0:
            off += 1
        elif gene - 1 in near[before[slot] - 1]:
            stepped += 1
        else:
            fresh += 1
        assert valid(poses, after, 0.0)
    # A fresh draw lands on a neighbour 12 % of the time, or on itself 1 %.
    assert off / trials == pytest.approx(0.1, abs=0.02)
    assert stepped / trials == pytest.approx(0.45 + 0.45 * 0.12, abs=0.04)
    assert fresh / trials == pytest.approx(0.45 * 0.87, abs=0.04)


def test_mutation_of_a_lone_gene_never_switches_it_off():
    """
    The lone gene in slot 1 is moved (neighbour or fresh draw) or kept, never switched off.

    (Switched off, repair would put a random gene in a random slot: slot 1 could empty.)
    """
    poses = spread_poses(2, 30)
    chromosomes = Chromosomes(poses, 3, 0.0, 1, random.Random(1))
    for _ in range(600):
        mutated = chromosomes.mutate(creator.BpoIndividual([0, 7, 0]))
        assert mutated[1] != 0 and valid(poses, mutated, 0.0)
        assert mutated[1] == 7 or mutated[0] == mutated[2] == 0


def test_mutation_changes_mutated_genes_slots_at_most_and_keeps_spacing():
    poses = spread_poses(4, 60, size=6.0)
    for mutated_genes in (1, 2, 3):
        chromosomes = Chromosomes(poses, 5, 0.5, mutated_genes, random.Random(mutated_genes))
        changes = []
        for _ in range(400):
            start = chromosomes.repair(creator.BpoIndividual([1, 2, 3, 4, 5]))
            before = list(start)
            after = chromosomes.mutate(start)
            assert valid(poses, after, 0.5)
            changes.append(sum(a != b for a, b in zip(before, after)))
        assert max(changes) <= mutated_genes + sum(g == 0 for g in before)
        assert np.mean(changes) > 0.6 * mutated_genes


def test_empty_neighbour_table_draws_anew():
    """One placement: no neighbours, the gene is redrawn (the only placement)."""
    poses = np.zeros((1, 3))
    chromosomes = Chromosomes(poses, 1, 0.0, 1, random.Random(0))
    assert chromosomes.neighbours.shape == (1, 0)
    for _ in range(50):
        assert list(chromosomes.mutate(creator.BpoIndividual([1]))) == [1]


def test_crossover_swaps_each_slot_with_probability_one_half():
    poses = spread_poses(6, 40, size=10.0)
    chromosomes = Chromosomes(poses, 4, 0.0, 1, random.Random(2))
    swaps = np.zeros(4)
    trials = 3000
    for _ in range(trials):
        first = creator.BpoIndividual([1, 2, 3, 4])
        second = creator.BpoIndividual([11, 12, 13, 14])
        a, b = chromosomes.crossover(first, second)
        assert a is first and b is second
        for slot in range(4):
            assert {a[slot], b[slot]} == {slot + 1, slot + 11}
            swaps[slot] += a[slot] == slot + 11
    assert swaps / trials == pytest.approx(np.full(4, 0.5), abs=0.04)


def test_crossover_repairs_both_children():
    """Two placements 0.1 m apart, spacing 0.5: a child holding both keeps the first."""
    poses = np.array([[0.0, 0, 0], [0.1, 0, 0], [3.0, 0, 0], [6.0, 0, 0]])
    chromosomes = Chromosomes(poses, 2, 0.5, 1, random.Random(0))
    for _ in range(100):
        a, b = chromosomes.crossover(creator.BpoIndividual([1, 3]),
                                     creator.BpoIndividual([4, 2]))
        assert valid(poses, a, 0.5) and valid(poses, b, 0.5)
        for child in (a, b):
            if child[0] == 1:
                assert child[1] in (3, 0)


def test_clone_copies_genes_and_a_valid_fitness_only():
    chromosomes = Chromosomes(spread_poses(0, 4), 2, 0.0, 1, random.Random(0))
    original = creator.BpoIndividual([1, 2])
    copy = chromosomes.clone(original)
    assert list(copy) == [1, 2] and copy is not original and not copy.fitness.valid
    original.fitness.values = (0.5, 3.0, 0.1)
    copy = chromosomes.clone(original)
    assert copy.fitness.values == (0.5, 3.0, 0.1)
    copy[0] = 4
    assert original[0] == 1
