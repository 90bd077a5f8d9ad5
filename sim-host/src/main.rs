fn main() {
    println!("comcal: the command line arrives with the software-in-the-loop issue");
}
