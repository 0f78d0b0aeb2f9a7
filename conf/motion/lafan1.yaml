# LAFAN1 retargeted to the G1 (Unitree's LAFAN1_Retargeting_Dataset, folder g1/: 30-fps CSVs),
# the paper's training and evaluation data. Point PGMT_LAFAN1_DIR at that folder, or pass
# motion.dataset=PATH. Motion groups come from the dataset's action names (the clip's file
# name is <action><take>_subject<actor>), one group per clip; README "Motion data" says why.
dataset: ${oc.env:PGMT_LAFAN1_DIR,null}
tag_rules:
  "walk*": locomotion
  "run*": locomotion
  "sprint*": locomotion
  "jumps*": dynamic
  "fight*": dynamic
  "dance*": expressive
  "fallAndGetUp*": ground
