"""The bus benchmark's delivery check on birdie's default transport: reliable puts of mixed
sizes (100 B to 300 kB) between two sessions all arrive. (Zenoh's low-latency transport,
which the benchmark measures too, loses some; birdie does not use it.)"""

from birdie.benchmarks.bus_latency import DELIVERY_ROUNDS, DELIVERY_SIZES, _delivery


def test_the_default_transport_delivers_every_reliable_put_of_mixed_sizes() -> None:
    result = _delivery({})
    assert result["sent"] == len(DELIVERY_SIZES) * DELIVERY_ROUNDS
    assert result["received"] == result["sent"]
    assert set(result["lost_by_size"].values()) == {0}
