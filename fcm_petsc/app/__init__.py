"""The programs: ``fcm-run`` (:mod:`.cli`) and one run of one scene (:mod:`.runner`)."""
