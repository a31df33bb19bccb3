"""The daemon's wire contract: what it publishes on ``wam/<arm>/state`` (the state record and everything
derived from it, ``wamrt.wire.state``) and the closed sets of names in it (``wamrt.wire.modes``). The loop
builds the record; the API, the recorder and the dashboard read it."""
