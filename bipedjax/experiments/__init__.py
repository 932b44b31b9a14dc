"""Experiments over seeds: the spec (`spec`: arms of a preset and overrides x seeds, a protocol),
the store of trained arms keyed by their whole config (`store`), the runner that trains,
evaluates and collects them (`runner`), statistics over seeds (`seedstats`, rliable), the report
(`report`, `figures`) and the built-in claims (`builtin`)."""
