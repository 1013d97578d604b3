"""A GigE Vision camera simulator: Aravis's fake GV camera with frames from the scene renderer."""
