"""The ``sfop`` command line (installed as ``sfop_cli``): a thin click layer over the library.

``main`` (the group) and ``common`` (errors, logging, the options built from
:class:`sfop.options.MatchOptions`); one module per family of commands: ``match``,
``evaluate`` (eval, show), ``collections`` (prepare, batch), ``info`` (check,
filters, presets).
"""
