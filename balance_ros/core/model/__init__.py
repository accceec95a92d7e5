"""Robot models, their contacts, joint orders and pushes."""
