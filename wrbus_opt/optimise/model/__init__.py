"""The formulation blocks: named free functions that each add one block of a Pyomo model
(formulations/*.md, same names).

* :mod:`~wrbus_opt.optimise.model.menu_model`: the menu formulation (``build_model``) and the
  first-stage choice ``x[b,o]`` (``add_block_options``) every formulation shares;
* :mod:`~wrbus_opt.optimise.model.extensive`: the extensive formulation (SoC recursion rows);
* :mod:`~wrbus_opt.optimise.model.risk_rows`, :mod:`~wrbus_opt.optimise.model.joint`: the risk
  target rows (fleet-mean, per-block, joint; robust over winters; strengthened joint rows);
* :mod:`~wrbus_opt.optimise.model.chargers`: terminal siting and charger counts;
* :mod:`~wrbus_opt.optimise.model.spares`: spare buses;
* :mod:`~wrbus_opt.optimise.model.bus_type`: one bus type for the fleet;
* :mod:`~wrbus_opt.optimise.model.cost`: the objective.

Data (the :class:`~wrbus_opt.optimise.menu.Menu`, the risk measure) and solving
(:mod:`wrbus_opt.optimise.plan`, :mod:`wrbus_opt.optimise.persistent`) live beside this package.
"""
