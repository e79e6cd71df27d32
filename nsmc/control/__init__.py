"""Control: the ``Controller`` base every law derives from (``controller``), the registry
that finds laws by name (``registry``), the gain rule from the model (``auto_gains``; its
helpers, the matched gains at given poles and the coupling of H, in ``gain_rule``, below it), the
two-velocity regressor (``regressor``) and the building blocks of the NSMC: the Adaline (``adaline``) and the time base generator (``tbg``).

The laws themselves live in the top-level ``controllers`` package. Imports only ``robots``.
"""
