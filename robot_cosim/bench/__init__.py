"""``bench``: the cost of the 10 ms loop on the machine it runs on.

- :mod:`.benchmark`: the per-block step costs through FMI and in-process (:func:`~.benchmark.run_benchmark`);
- :mod:`.cosim`: whole co-simulations under both masters, beside the C floor of their FMI calls;
- :mod:`.sweep`: the campaign throughput with 1 and with 2 workers;
- :mod:`.report`: the markdown tables ``bench`` prints and the JSON file.
"""
