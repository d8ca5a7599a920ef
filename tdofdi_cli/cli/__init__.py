"""The command-line shell: parse options, call one core function, render. Only here is click."""
