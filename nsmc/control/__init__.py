"""Control: the ``Controller`` base every law derives from (``controller``), the registry
that finds laws by name (``registry``), the matched-gain rule (``gain_rule``) and the
building blocks of the NSMC: the Adaline (``adaline``) and the time base generator (``tbg``).

The laws themselves live in the top-level ``controllers`` package. Imports only ``robots``.
"""
