from ankle_jax.cli import main

main(prog_name="ankle-jax")
