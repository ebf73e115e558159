"""One module per ``wnchl`` subcommand (see ``wnchl.cli``)."""
