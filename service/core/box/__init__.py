"""On-line step 3 for a perceived object (paper §2.1: the box is the object's bounding
box): every way of taking an oriented box with the paper's grasp, looked up in the table and
ranked."""
