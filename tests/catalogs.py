"""A small user catalog folder in MGDB format, for the catalog and drive tests."""


def folder(tmp_path, motors, gearboxes="", compat=""):
    head_m = "key,manufacturer,ID,type,V,k_t,R,L,mass,inertia,omega_nl,I_nl,I_nom,max_int_torque,max_int_speed,Rth1,Rth2\n"
    head_g = "key,manufacturer,ID,type,stages,ratio,mass,inertia,efficiency,direction,max_int_torque,max_cont_torque\n"
    (tmp_path / "my_motors.csv").write_text(head_m + motors)
    (tmp_path / "my_gearboxes.csv").write_text(head_g + gearboxes)
    (tmp_path / "my_compatibility.csv").write_text(compat)
    return tmp_path


GOOD_M = "CU_M1,Me,M1,BLDC,24,0.05,0.2,1e-4,0.3,3e-5,500,0.2,5,1.0,inf,2,5\n"
GOOD_G = "CU_G1,Me,G1,planetary,2,20,0.2,1e-7,0.8,1,8,5\nCU_G2_R5,Me,G2,spur,1,5,0.1,1e-7,0.9,1,3,2\n"

#: Three motors and three gearboxes with every limit finite, for the drive sweeps.
MOTORS3 = ("CU_A,Me,A,BLDC,48,0.05,0.15,1e-4,0.3,3e-5,900,0.2,6,1.0,inf,2,5\n"
          "CU_B,Me,B,DC,36,0.08,0.4,2e-4,0.5,6e-5,500,0.1,4,inf,700,3,6\n"
          "CU_C,Me,C,BLDC,48,0.12,0.3,1e-4,0.9,1e-4,400,0.1,7,3.0,inf,1,4\n")
GEARS3 = ("CU_G10,Me,G10,planetary,1,10,0.1,1e-7,0.9,1,40,25\nCU_G35,Me,G35,planetary,2,35,0.2,2e-7,0.8,1,60,45\n"
         "CU_G80,Me,G80,planetary,3,80,0.3,3e-7,0.7,1,80,50\n")
COMPAT3 = "CU_A,CU_G*\nCU_B,CU_G35,CU_G80\nCU_C,CU_G*\n"
#: A drive spec's axes and model for MOTORS3 x GEARS3: 4 stage ratios x 27 SEA+UPS spring configurations.
AXES3 = """[axes]
stage_ratio = [1.0, 2.5, 6.0, 15.0]
k_s = [250.0, 600.0, "inf"]
k_p = [0.0, 150.0, 350.0]
theta_eq_deg = [-4.0, 0.0, 4.0]
[model]
driver_current = 40.0
u_max = 60.0
"""
