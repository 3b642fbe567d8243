"""What an FMU or a scenario holds, as tables: for ``stewart-fmu info`` and the generated docs."""
