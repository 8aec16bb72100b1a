"""One module per verb of the ``executive`` command."""
