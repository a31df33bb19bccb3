"""The benchmarks and their process harnesses, above the product (they may import any layer; nothing in the
product imports them): ``wamrt bench``, ``wamrt telemetry-bench``, ``wamrt dashboard-bench``
(:mod:`wamrt.bench.cli`).

- :mod:`~wamrt.bench.loop`: the daemon's loop timing against cyclictest, the soak, the failover bench;
- :mod:`~wamrt.bench.bus`: bus round trips; :class:`~wamrt.bench.bus.FakeArmProcess`, an emulated arm as
  a child process driven through its stdin (also the tests' harness);
- :mod:`~wamrt.bench.system`: an emulator and a daemon as subprocesses for one arm (tests, benches);
- :mod:`~wamrt.bench.estimation`, :mod:`~wamrt.bench.emulator`: observer figures, emulator cost;
- :mod:`~wamrt.bench.telemetry`: state rate and seq accounting, the loop with telemetry on and off;
- :mod:`~wamrt.bench.dashboard`, :mod:`~wamrt.bench.dashboard_loop`: GUI latency and CPU in a browser,
  the loop with the dashboard open and blank.
"""
