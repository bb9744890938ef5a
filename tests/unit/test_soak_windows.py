"""When the soak benchmark writes a window record (the edges in vehicle time, and the end of the flight)."""

from __future__ import annotations

from a2cpid_mav.soak import WindowEdges


def test_a_record_at_each_edge_and_edges_passed_between_polls_close_together() -> None:
    edges = WindowEdges(6.0)
    assert not edges.due(5.9, 590, finished=False)
    assert edges.due(6.0, 600, finished=False)
    edges.close(6.0, 600)
    assert not edges.due(11.0, 1100, finished=False)
    assert edges.due(19.0, 1900, finished=False)  # two edges (12 and 18 s) passed since the last poll
    edges.close(19.0, 1900)
    assert edges.next_edge_s == 24.0 and edges.steps_at == 1900


def test_the_end_of_the_flight_gives_a_last_record_only_if_something_was_flown_since() -> None:
    edges = WindowEdges(6.0)
    assert edges.due(18.0, 1800, finished=False)
    edges.close(18.0, 1800)
    assert not edges.due(18.0, 1800, finished=True), "no empty last window"
    assert edges.due(18.01, 1801, finished=True), "the last partial window"


def test_a_flight_shorter_than_one_window_still_gives_one_record() -> None:
    edges = WindowEdges(60.0)
    assert not edges.due(3.0, 300, finished=False)
    assert edges.due(3.0, 300, finished=True)
    edges.close(3.0, 300)
    assert not edges.due(3.0, 300, finished=True)


def test_a_window_far_shorter_than_the_poll_closes_in_one_step() -> None:
    edges = WindowEdges(1e-6)  # the old loop stepped through the 1.8e9 edges one by one
    edges.close(1800.0, 180_000)
    assert 1800.0 < edges.next_edge_s <= 1800.0 + 2e-6
    assert not edges.due(1800.0, 180_000, finished=False)
