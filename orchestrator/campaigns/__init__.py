"""Monte-Carlo campaigns: many perturbed runs of one scenario on a Dask cluster.

Built on the master's core (:mod:`orchestrator.scenario`, :mod:`orchestrator.master`,
:mod:`orchestrator.results`, :mod:`orchestrator.files`); no module of the core imports it.

- :mod:`.sweep`: the client side, :func:`~.sweep.run_campaign` (its docstring has the contract
  of the callables and of the result file);
- :mod:`.spec`: what a campaign runs (:class:`~.spec.Campaign`) and what a run of it did;
- :mod:`.content`, :mod:`.cache`, :mod:`.jobs`: what travels to the workers by content, the
  workers' cache of it, the tasks;
- :mod:`.worker`, :mod:`.worker_server`, :mod:`.cluster`: the worker side, the server local
  workers are forked from, the Dask client;
- :mod:`.result_file`, :mod:`.rows`: ``campaign.csv`` and ``campaign.json`` written and read.
"""
