"""The robot as tools draw it: ``foxglove`` (the view named in the deployments' ``[foxglove]``)."""
