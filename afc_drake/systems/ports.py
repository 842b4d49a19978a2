"""Output ports that read one computed result: one computation per tick, many ports."""


def declare_field_outputs(system, cache_entry, fields) -> None:
    """Declares on ``system`` one vector output port per ``(name, size, attribute)`` of
    ``fields``, each holding that attribute of ``cache_entry``'s value. The value is computed once
    per change of the cache entry's prerequisites and shared by all the ports."""
    for name, size, attribute in fields:
        def calc(context, output, attribute=attribute):
            output.SetFromVector(getattr(cache_entry.Eval(context), attribute))

        system.DeclareVectorOutputPort(name, size, calc, prerequisites_of_calc={cache_entry.ticket()})
